"""What a run leaves behind: results, metrics, figures, animation, tables, the results page."""
