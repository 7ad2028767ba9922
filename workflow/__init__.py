"""Decks, protocols, runs: everything that drives LIGGGHTS."""
