"""swarm: leader-follower formation control for differential-drive robots."""

__version__ = "0.1.0"
