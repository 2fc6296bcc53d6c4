id: FetchReach
