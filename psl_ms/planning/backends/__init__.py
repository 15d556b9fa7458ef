"""Planner backends, imported only when chosen, so `openai` and `transformers` stay optional."""
