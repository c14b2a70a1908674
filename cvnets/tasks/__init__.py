"""One LightningModule per task; `VisionTask` holds what they share."""
