"""What the study scripts share: the Push-T study's settings, its trainer (lerobot-train fed training windows
from memory), the states where demonstrations split, GIFs, and the machine description every result records."""
