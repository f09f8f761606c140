"""The console's GUI panels: the Live, Set-up, Record, Train and Queue tabs, the replay controls, the legend, the arm read-out."""
