"""aero package."""
