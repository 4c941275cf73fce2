"""structure package."""
