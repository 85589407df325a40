"""Tests of the periodic optimal control tool."""
