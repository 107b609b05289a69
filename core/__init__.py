"""Pavlov's pure computation: world, simulator, perception, learning, navigation, views.

Nothing in this package imports the web framework, viser or the database.
"""
