"""Faces over the one simulator: gymnasium (joint), PettingZoo (parallel), SB3 (one sub-env per UAV)."""
