"""Shared helpers of the distributed processes (hiril.sim, hiril.gate, hiril.learner,
hiril.operator, hiril.up): CLI plumbing, process control, the durable transition log."""
