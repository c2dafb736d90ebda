"""The risk gate: the per-step decision, the threshold and takeover rules, station arbitration
(pure: decision, intervention, arbitration, book) and the gate service around them (service,
config, desk, shipper; `python -m hiril.gate`). The pure modules import no zenoh, msgspec or
libsumo (tests/test_layering.py).
"""
