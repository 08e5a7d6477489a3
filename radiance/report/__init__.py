"""`radiance report`: one HTML page (and Markdown) of a run or a comparison."""

from radiance.report.write import write_report

__all__ = ["write_report"]
