"""Q-filter synthesis engines."""
