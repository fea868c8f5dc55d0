"""FMU adapters (thin: ports ↔ components) and the build that packs them (`make fmus`)."""
