"""Analysis of run folders: statistics across seeds and figures."""
