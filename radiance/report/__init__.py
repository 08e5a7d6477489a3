"""`radiance report`: one HTML page (and Markdown) of a run or a comparison."""
