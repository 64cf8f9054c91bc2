"""srs-drake: whole-arm collision avoidance for 7-DoF S-R-S arms with a repulsive reaction
vector generator (Luo, Ko, Chung, Chatila), built on Drake."""

__version__ = "0.1.0"
