id: FetchPickAndPlace
