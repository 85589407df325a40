"""Tests of the periodic-cruise tool."""
