"""conav-drake: patient-robot co-navigation of crowded hospitals as a Drake systems diagram."""

__version__ = "0.1.0"
