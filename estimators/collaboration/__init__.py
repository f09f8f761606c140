"""A giver's level of collaboration: the cues of each handover and the per-giver estimate (thesis ch. 8)."""
