"""Sequencing: perceive the scene from the global RGB-D cameras and move the arm to each stage."""
