id: MH-3
