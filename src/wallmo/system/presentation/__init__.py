"""Presentation: plots, progress bars and the text of messages and tables."""
