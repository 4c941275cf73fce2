"""Figures and reports (plotting lives apart from computing: it only reads artefacts)."""
