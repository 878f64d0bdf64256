"""Evaluation (success vs samples), tuning (grid search per sample count) and reports."""
