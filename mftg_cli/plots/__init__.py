"""Figures drawn from results (matplotlib, Agg backend): each function returns the arrays it
drew, so tests check the data behind every image."""
