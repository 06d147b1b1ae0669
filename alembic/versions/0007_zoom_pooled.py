"""zoom_pooled: zoom profiles say when an interval uses the camera's pooled statistics,
and where the camera's focal range came from (lensfun or the enrollment)

Revision ID: 0007_zoom_pooled
Revises: 0006_pces
Create Date: 2026-12-17
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0007_zoom_pooled'
down_revision: str | None = '0006_pces'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('lensprint_zoom_profiles') as batch:
        batch.add_column(sa.Column('pooled', sa.Boolean(), server_default=sa.false(),
                                   nullable=False))
        batch.add_column(sa.Column('range_source', sa.String(length=16), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('lensprint_zoom_profiles') as batch:
        batch.drop_column('range_source')
        batch.drop_column('pooled')
