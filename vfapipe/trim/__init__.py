"""trim package."""
