"""Python client of the lprnet registration service (see README: Python client)."""
from lprnet_client.client import Client, chunks, health, register, settings, train
from lprnet_client.las import Cloud, read_las

__all__ = ["Client", "Cloud", "chunks", "health", "read_las", "register", "settings", "train"]
