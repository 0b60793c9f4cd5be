"""Result files: the figures, the HTML replay, the log as CSV, and their helper processes."""
