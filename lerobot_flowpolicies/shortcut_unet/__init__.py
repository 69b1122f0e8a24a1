from lerobot_flowpolicies.shortcut_unet.configuration_shortcut_unet import ShortcutUnetConfig

__all__ = ["ShortcutUnetConfig"]
