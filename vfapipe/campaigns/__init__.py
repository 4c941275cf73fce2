"""Closed- and open-loop campaigns (seed Section IV)."""
