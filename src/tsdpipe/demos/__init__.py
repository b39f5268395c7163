"""Demonstrations: the scripted experts, Robomimic downloads and their import (rules/demos.smk)."""
