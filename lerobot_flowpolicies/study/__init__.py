"""The Push-T study's training path: lerobot-train itself, fed training windows from memory."""
