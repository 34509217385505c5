"""Marco Polo's contract: names, QoS profiles, domain types, codecs and scenarios.

Everything that two nodes must agree on lives here, so that no publisher or subscriber
spells a topic, a frame or a QoS of its own.
"""
