"""Closed-loop benchmark: metrics, route runner, results store."""
