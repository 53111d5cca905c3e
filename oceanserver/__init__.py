"""SINMOD ocean-model reader and the TCP ocean server."""
