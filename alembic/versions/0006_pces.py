"""pces: each file's PCE against the fingerprint builds, taken by the workers

Revision ID: 0006_pces
Revises: 0005_header_signature
Create Date: 2026-12-17
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0006_pces'
down_revision: str | None = '0005_header_signature'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_ID = sa.BigInteger().with_variant(sa.Integer(), 'sqlite')


def upgrade() -> None:
    op.create_table(
        'lensprint_pces',
        sa.Column('id', _ID, autoincrement=True, nullable=False),
        sa.Column('file_id', _ID, nullable=False),
        sa.Column('fingerprint_id', _ID, nullable=False),
        sa.Column('algorithm_version', sa.String(length=64), nullable=False),
        sa.Column('pce', sa.Float(), nullable=False),
        sa.Column('quarter_turns', sa.Integer(), nullable=False),
        sa.Column('exact', sa.Boolean(), nullable=False),
        sa.Column('created_at', sa.DateTime(timezone=True),
                  server_default=sa.text('(CURRENT_TIMESTAMP)'), nullable=False),
        sa.ForeignKeyConstraint(
            ['file_id'], ['lensprint_evidence_files.id'],
            name=op.f('fk_lensprint_pces_file_id_lensprint_evidence_files')),
        sa.ForeignKeyConstraint(
            ['fingerprint_id'], ['lensprint_prnu_fingerprints.id'],
            name=op.f('fk_lensprint_pces_fingerprint_id_lensprint_prnu_fingerprints')),
        sa.PrimaryKeyConstraint('id', name=op.f('pk_lensprint_pces')),
        sa.UniqueConstraint(
            'file_id', 'fingerprint_id', 'algorithm_version',
            name=op.f('uq_lensprint_pces_file_id_fingerprint_id_algorithm_version')),
    )
    with op.batch_alter_table('lensprint_pces') as batch_op:
        batch_op.create_index(batch_op.f('ix_lensprint_pces_file_id'), ['file_id'],
                              unique=False)
        batch_op.create_index(batch_op.f('ix_lensprint_pces_fingerprint_id'),
                              ['fingerprint_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('lensprint_pces') as batch_op:
        batch_op.drop_index(batch_op.f('ix_lensprint_pces_fingerprint_id'))
        batch_op.drop_index(batch_op.f('ix_lensprint_pces_file_id'))
    op.drop_table('lensprint_pces')
