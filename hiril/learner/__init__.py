"""The learner service (`python -m hiril.learner`): replay, updates, the rate limiter, checkpoints,
versioned weights (service), and its durable state (state).
"""
