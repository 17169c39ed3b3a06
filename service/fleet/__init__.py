"""Fleets: certificates for TLS with mutual authentication, and the router's access control."""
