"""Luxonis OAK-D through depthai (the optional extra [oak])."""
