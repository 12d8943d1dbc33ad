"""Shared topic names, QoS profiles, parameter validation and message codecs."""
