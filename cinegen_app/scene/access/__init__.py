"""Who may do what: operator and viewer roles, tokens and their URLs (`roles`), and what a viewer
page shows of it (`roles_gui`)."""
