"""Analysis: exact solutions, error norms, conservation."""
