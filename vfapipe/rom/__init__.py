"""rom package."""
