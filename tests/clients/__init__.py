"""Real clients against a live server."""
