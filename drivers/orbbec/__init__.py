"""Orbbec Astra / Femto / Gemini through pyorbbecsdk (the optional extra [orbbec])."""
