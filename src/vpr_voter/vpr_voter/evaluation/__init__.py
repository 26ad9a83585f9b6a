"""The offline evaluator: ballots from bags, the same rules as the live voter (batch API), metrics, report."""
