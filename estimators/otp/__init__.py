"""The engine's stages from a body to an OTP: intent, static, dynamic (thesis and matched), evidence gate, fusion."""
