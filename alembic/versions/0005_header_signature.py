"""header_signature: the JPEG header signature stored with each image record

Revision ID: 0005_header_signature
Revises: 0004_prnu
Create Date: 2026-12-17
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy import Text
from sqlalchemy.dialects import postgresql

revision: str = '0005_header_signature'
down_revision: str | None = '0004_prnu'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('lensprint_image_records') as batch:
        batch.add_column(sa.Column(
            'header_signature',
            sa.JSON().with_variant(postgresql.JSONB(astext_type=Text()), 'postgresql'),
            nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('lensprint_image_records') as batch:
        batch.drop_column('header_signature')
