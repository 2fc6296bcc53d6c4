id: MH-2
