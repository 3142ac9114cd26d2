"""Raw trip and zone files -> canonical trip/zone tables; cleaning reports; downloads; the demo city."""
