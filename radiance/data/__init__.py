"""Datasets: cameras + images + split, read from every supported folder format behind one loader."""
